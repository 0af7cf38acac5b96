"""Foundations every layer uses: configuration, the content-keyed cache, progress, errors."""
