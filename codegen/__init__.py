"""CasADi code generation: describe -> generate C -> compile -> load (see ``ospnn.codegen.pipeline``)."""

if __name__ != "ospnn.codegen":  # the repository root on sys.path would load this folder twice
    raise ImportError(f"import ospnn.codegen, not {__name__}: the folder codegen/ installs as ospnn.codegen")
