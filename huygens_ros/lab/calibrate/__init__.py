"""Calibration of the twin from crossing times: the model's parameters, with intervals.

``huygens-rig calibrate`` (:mod:`.cli`): a recording (a bag, or a file ``import`` takes)
-> omega, eps, alpha, rho, the gates' timing error and the common noise
(:mod:`.timing`, :mod:`.omega`, :mod:`.inference`, :mod:`.intervals`), a parameter file
that reproduces the case, and figures (:mod:`.figures`); ``--decay`` (:mod:`.decay`);
``--validate`` (:mod:`.validate`).  The method and its checks: docs/CALIBRATION.md.
"""
