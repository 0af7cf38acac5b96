"""Property verification and linear analyses of the NN controller (issue 4).

``region``      sets of joint states over which the properties are claimed
``evaluate``    batched evaluation of the model's CasADi Functions over many states
``properties``  P1-P4 of the paper (eqs. 7-13), sampled and pushed further with IPOPT
``lyapunov``    ideal weights, ZM, wM, br and bZ (eqs. 36, 56, 57) checked against a run
``linear``      filtered-error loop and the sampled inverse-dynamics loop (python-control)
``verify``      everything above as one JSON-ready result, a table, plots, a CLI entry point
"""

if __name__ != "ospnn.analysis":  # the repository root on sys.path would load this folder twice
    raise ImportError(f"import ospnn.analysis, not {__name__}: the folder analysis/ installs as ospnn.analysis")
