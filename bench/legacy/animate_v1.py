"""The first version of the wind (the paper's displacement sway, leaves displaced by flutter),
kept for before/after measurements only (bench/bench_wind_shape.py).  Same inputs as
:mod:`vegbake.wind.animate`; time unwrapped, ``level_length`` unused."""

from __future__ import annotations

import numpy as np

from vegbake.wind.animate import X, Y, decode_packed, quat_rotate, sample_noise


def _rodrigues(v, axis, theta):
    c, s = np.cos(theta), np.sin(theta)
    return v * c + np.cross(axis, v) * s + np.outer(v @ axis, axis) * (1 - c)


def branch_displacement(weights, rows, packed, noise, params, t, levels=4):
    weights = np.asarray(weights, np.float64)
    rows = np.asarray(rows).astype(np.int64)
    d = np.zeros((len(weights), 3))
    if len(weights) == 0 or len(packed) == 0:
        return d
    wind = params.wind_vector
    q_all, phase_all = decode_packed(packed)
    for k in range(min(levels, 4)):
        idx = np.where(rows[:, k] >= 0)[0]
        if not len(idx):
            continue
        q, phase = q_all[rows[idx, k]], phase_all[rows[idx, k]]
        right, up = quat_rotate(q, X), quat_rotate(q, Y)
        nz = sample_noise(noise, t * params.speed[k] + phase, phase + 0.25 * k)
        f = params.amplitude[k] * params.strength * np.power(weights[idx, k], params.bend[k])
        a = nz[:, 0] + params.push * (right @ wind)
        b = nz[:, 1] + params.push * (up @ wind)
        d[idx] += f[:, None] * (a[:, None] * right + b[:, None] * up)
    return d


def animate_leaves(positions, normals, weights, rows, pivot, packed, noise, params, t, levels=4):
    positions = np.asarray(positions, np.float64)
    pivot = np.asarray(pivot, np.float64)
    d = branch_displacement(weights, rows, packed, noise, params, t, levels)
    w = params.wind_vector
    p0, phi = pivot[:, :3], pivot[:, 3]
    rel = positions - p0
    axis = np.cross(Y, w)
    axis /= np.linalg.norm(axis)
    theta = params.leaf_turn * params.strength
    gs = params.gust_scale
    g = sample_noise(noise, (p0[:, 0] - w[0] * params.gust_speed * t) / gs,
                     (p0[:, 2] - w[2] * params.gust_speed * t) / gs)
    h = sample_noise(noise, t * params.flutter_speed + phi, phi + 0.5)
    e = params.gust * g + params.flutter * h
    side = np.cross(w, Y)
    mag = params.strength * np.linalg.norm(rel, axis=1)
    flutter = mag[:, None] * (e[:, 0:1] * w + e[:, 1:2] * Y + e[:, 2:3] * side)
    return (p0 + _rodrigues(rel, axis, theta) + flutter + d,
            _rodrigues(np.asarray(normals, np.float64), axis, theta))
