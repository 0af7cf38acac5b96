"""The compiled closed-loop simulation of the three controllers (paper section 4.1)."""
