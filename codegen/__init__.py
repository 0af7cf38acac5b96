"""CasADi code generation: describe -> generate C -> compile -> load (see ``codegen.pipeline``)."""
