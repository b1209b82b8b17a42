"""Standard experiments beyond the chapter, as library functions the CLI and the notebooks call.

- :mod:`~zdpin.experiments.noise`: plain vs integration-enhanced ZD under noise in the model's
  dynamics, on the chapter's arms and the Panda (``zdpin noise``);
- :mod:`~zdpin.experiments.activations`: convergence of each activation function from a large
  initial error, and the sign-bi-power's fixed-time settling.
"""
