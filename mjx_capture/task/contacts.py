"""Gripper-target contact from MJX's contact list: the one place that reads MJX's private data.

MJX 3.17 keeps the JAX backend's contacts in `data._impl.contact` (geom pairs and signed
distances); there is no public accessor. Every use goes through `contact_list` so that a change of
MJX breaks one function, and tests/test_contacts.py fails loudly (against C MuJoCo's contacts)
rather than the reward silently losing its contact term.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def contact_list(data) -> tuple[jax.Array, jax.Array]:
  """(geom pairs (C, 2), signed distances (C,)) of every candidate contact MJX computed."""
  impl = getattr(data, "_impl", None)
  contact = getattr(impl, "contact", None)
  if contact is None or not hasattr(contact, "geom") or not hasattr(contact, "dist"):
    raise RuntimeError("this MJX release keeps contacts elsewhere than data._impl.contact "
                       "(geom, dist): update mjx_capture/task/contacts.py")
  return contact.geom, contact.dist


def between(data, geoms_a: np.ndarray, geom_b: int, below: float) -> jax.Array:
  """True when any contact between a geom of `geoms_a` and `geom_b` has distance < `below`."""
  geom, dist = contact_list(data)
  g0, g1 = geom[:, 0], geom[:, 1]
  pair = (jnp.isin(g0, geoms_a) & (g1 == geom_b)) | (jnp.isin(g1, geoms_a) & (g0 == geom_b))
  return jnp.any(pair & (dist < below))
