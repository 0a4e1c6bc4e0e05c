"""Regressor columns of the built-in plants (one module per plant), declared with
:mod:`flexid.regressors` — the same mechanism a user's own model uses.

A plant names its module as ``regressor_module`` and :mod:`flexid.plants` imports it,
which registers the model under the plant's name:

* ``motor_stand`` -> ``"motor-stand"`` (eq. 8.5 on a single motor),
* ``two_link`` -> ``"two-link-flexible-joint"`` (eq. 8.1-8.3, 8.5-8.6, motor stands),
* ``kuka_ir161`` -> ``"kuka-ir161"`` (eq. 9.6-9.7, rigid-body parameters) and
  ``"kuka-ir161-motor-springs"`` (eq. 9.4-9.5, the springs from noise records),
* ``scara_s600`` -> ``"scara-s600"`` (Farah eq. 2 in base parameters).
"""
