"""Pepper right-arm retargeting from shoulder, elbow and wrist positions (PROTOCOL.md §4)."""

from __future__ import annotations

import numpy as np

PEPPER_JOINTS = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")
_EPS = 0.0087  # ~0.5 degrees: keeps the joints off their singular limits
_LIM = 1.562


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between rows of ``a`` and ``b``; cosines within isclose of ±1 snap to ±1."""
    c = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    c = np.where(np.isclose(c, 1.0), 1.0, c)
    c = np.where(np.isclose(c, -1.0), -1.0, c)
    return np.arccos(c)


def _rot_y(t: np.ndarray) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def _rot_z(t: np.ndarray) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def pepper_right_arm(shoulder: np.ndarray, elbow: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Pepper's 4 right-arm angles (rad) per frame: ``[pitch, shoulder roll, elbow yaw, elbow roll]``.

    Inputs are (T, 3) positions in the body frame (x forward, y left, z up).
    ``u = E - S``, ``f = W - E``;
    elbow roll = clip(angle(u, f), 0.0087, 1.562);
    shoulder roll = clip(arcsin(min(u_y, -0.0087) / |u|), -1.562, -0.0087);
    shoulder pitch = atan2(max(u_x, 0), u_z) - pi/2;
    elbow yaw = angle(R_y(pitch) R_z(roll_s) R_z(roll_e) [|f|, 0, 0], f).
    """
    u = np.asarray(elbow, np.float64) - np.asarray(shoulder, np.float64)
    f = np.asarray(wrist, np.float64) - np.asarray(elbow, np.float64)
    roll_e = np.clip(_angle(u, f), _EPS, _LIM)
    # the ratio leaves [-1, 1] only for an upper arm shorter than _EPS (a tracking glitch)
    ratio = np.clip(np.minimum(u[:, 1], -_EPS) / np.linalg.norm(u, axis=-1), -1.0, 1.0)
    roll_s = np.clip(np.arcsin(ratio), -_LIM, -_EPS)
    pitch = np.arctan2(np.maximum(u[:, 0], 0.0), u[:, 2]) - np.pi / 2
    fx = np.zeros_like(f)
    fx[:, 0] = np.linalg.norm(f, axis=-1)
    rot = _rot_y(pitch) @ _rot_z(roll_s) @ _rot_z(roll_e)  # (T, 3, 3)
    yaw = _angle(np.einsum("tij,tj->ti", rot, fx), f)
    return np.stack([pitch, roll_s, yaw, roll_e], axis=-1)
