"""The tendon finger's MJCF export, re-exported from `jaxfinger.dynamics.tendon_mjcf` (its home
since `jf.plants.to_mjcf` serves every preset; kept here for existing imports)."""

from __future__ import annotations

from ..dynamics.tendon_mjcf import joint_addresses, to_mjcf

__all__ = ["joint_addresses", "to_mjcf"]
