"""Scaling out: device sharding, parameter sweeps and sensitivities.

sharding     spread a batched evaluation over all devices
evaluate     `jf.evaluate`: the costs of a batch of gains on every local device
axes         sweep axes (`plant.tendon_stiffness=log:1:1000:40`), grids, random and Sobol points
sweep        `jf.sweep`: chunked, resumable sweeps over data and static axes
table        `SweepResult`, the tidy table of a sweep (CSV, .npz)
sensitivity  `jf.sensitivity`: d metric / d parameter, autodiff and finite differences
"""
