"""Flatten a (possibly nested) python-control interconnection into leaf blocks.

python-control describes an interconnection S by three matrices over its
subsystems' signals: sub inputs ``v = connect_map @ w + input_map @ e`` and
outputs ``y = output_map @ [w; v]``, where ``w`` are the subsystem outputs and
``e`` the external inputs. A subsystem may itself be an interconnection.
This module composes those maps down to the leaf blocks (nonlinear blocks and
state-space systems), giving constant matrices with

    U = A @ Y + B @ e,        y = C @ Y + D @ e,

over all leaf outputs Y and leaf inputs U. Each leaf's parameters are those
python-control's ``_update_params`` gives it: ``leaf.params``, updated by
the params of each enclosing interconnection from the innermost out, then by
the user's params.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
from scipy.linalg import block_diag

__all__ = ["Flat", "flatten"]


@dataclass
class Flat:
    """Leaves (system, name, params before user params) and the composed maps."""

    leaves: list[tuple[Any, str, dict[str, Any]]]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def _is_composite(sys: Any) -> bool:
    return isinstance(sys, ct.InterconnectedSystem) and not isinstance(sys, ct.StateSpace)


def _nilpotent_inverse(K: np.ndarray, where: str) -> np.ndarray:
    """(I - K)^-1 as a finite sum, if the pure-gain paths K contain no loop."""
    n = K.shape[0]
    M, P = np.eye(n), np.eye(n)
    for _ in range(n):
        P = P @ K
        if not np.any(P):
            return M
        M = M + P
    raise ValueError(f"algebraic loop detected in '{where}': a loop of direct gain paths")


def flatten(sys: Any, prefix: str = "", outer: dict[str, Any] | None = None) -> Flat:
    """Compose the connection maps of ``sys`` down to its leaf blocks.

    Parameters
    ----------
    sys : python-control I/O system
        A leaf block or an (optionally nested) interconnection.
    prefix : str, optional
        Prefix of the leaf names (``"outer."`` for the blocks of a nested ``outer``).
    outer : dict, optional
        The params of the enclosing interconnections, merged innermost first.
    """
    outer = {} if outer is None else outer
    if not _is_composite(sys):
        m, p = sys.ninputs, sys.noutputs
        base = dict(getattr(sys, "params", None) or {}) | outer
        leaf = (sys, prefix + str(sys.name), base)
        return Flat([leaf], np.zeros((m, p)), np.eye(m), np.eye(p), np.zeros((p, m)))
    names = {idx: nm for nm, idx in sys.syslist_index.items()}
    parts = []
    inner = dict(sys.params) | outer
    for i, sub in enumerate(sys.syslist):
        label = prefix + str(names.get(i, sub.name))
        if _is_composite(sub):
            parts.append(flatten(sub, label + ".", inner))
        else:
            part = flatten(sub, "", inner)
            part.leaves = [(sub, label, part.leaves[0][2])]
            parts.append(part)
    Abd = block_diag(*[f.A for f in parts])
    Bbd = block_diag(*[f.B for f in parts])
    Cbd = block_diag(*[f.C for f in parts])
    Dbd = block_diag(*[f.D for f in parts])
    CM = np.asarray(sys.connect_map, dtype=float)
    IM = np.asarray(sys.input_map, dtype=float)
    OM = np.asarray(sys.output_map, dtype=float)
    pw = CM.shape[1]
    OMw, OMv = OM[:, :pw], OM[:, pw:]
    M = _nilpotent_inverse(CM @ Dbd, sys.name)
    # v = M (CM Cbd Y + IM e); U = Abd Y + Bbd v; y = OMw (Cbd Y + Dbd v) + OMv v
    vY, ve = M @ CM @ Cbd, M @ IM
    G = OMw @ Dbd + OMv
    leaves = [leaf for f in parts for leaf in f.leaves]
    return Flat(leaves, Abd + Bbd @ vY, Bbd @ ve, OMw @ Cbd + G @ vY, G @ ve)
