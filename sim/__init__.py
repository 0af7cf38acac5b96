"""The compiled closed-loop simulation of the three controllers (paper section 4.1)."""

if __name__ != "ospnn.sim":  # the repository root on sys.path would load this folder twice
    raise ImportError(f"import ospnn.sim, not {__name__}: the folder sim/ installs as ospnn.sim")
