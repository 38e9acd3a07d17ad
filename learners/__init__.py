"""Learners: the paper's DCAE and LSTM-RNN, their confidence signals, checkpoints and training loops.

Depends on numpy, h5py and torch only (matplotlib and tqdm for figures and progress); it never
imports the workbench, the planners or a simulator. Modules, one concept each:

    configs      the frozen training, LSTM and calibration configs (torch-free: the CLI reads its defaults)
    experiments  parse the paper's experiment names (``A1-A7r_s1s4``) into data selections
    data         read episodes from HDF5 files in the documented layout; image and sequence sets
    layers       a fast, exact sub-pixel implementation of ConvTranspose2d
    dcae         the deep convolutional auto-encoder (130x130 image -> 10 features)
    lstm         the LSTM-RNN over (features, joint angles) at t -> t+1, with its normalisation
    confidence   novelty, surprise and MC-dropout signals, quantile calibration, a hysteresis gate
    checkpoint   self-describing checkpoints and the loaders that check them
    predictor    the online predictor: a fixed-length input queue, ``reset()`` and ``step(obs)``
    figures      loss curves and the Fig. 7 style reconstruction figure
    train        training loops: progress bars, seeds, devices, precision
    jobs         end-to-end training jobs: episodes in, calibrated checkpoint and figures out
    synthetic    synthetic episodes in the documented layout, for benchmarks and development

``import learners`` is cheap: torch is imported by the modules that need it. Guide: docs/learners.md.
"""

from learners.version import __version__

__all__ = ["__version__"]
