"""Planar N-link pendulum chains as model files (for scaling studies and validation).

:func:`chain_toml` writes the model file of a chain of ``n`` slender bars: bar 1
pinned to the ground at its end ``A``, bar ``k + 1``'s end ``A`` pinned to bar
``k``'s end ``B``, gravity along -y. The states are every bar's absolute angle
``link<k>_theta`` (from +x) and rate ``link<k>_omega``; the parameters ``g`` and
every bar's ``link<k>_m`` and ``link<k>_J`` (slender: ``m L^2 / 12``). Its initial
state ``default`` holds every bar at ``theta0`` (rad) at rest.

Example
-------
>>> from mechanisms.chain import write_chain
>>> path = write_chain("chain8.toml", 8)        # doctest: +SKIP

then ``bondleg simulate --model chain8.toml --t-end 1 --out c.csv``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["chain_toml", "write_chain"]


def chain_toml(n: int, *, length: float = 0.5, mass: float = 1.0, theta0: float = -0.5,
               name: str | None = None) -> str:
    """The model-file text of a planar chain of `n` equal slender bars.

    Parameters
    ----------
    n : int
        Number of bars (1 to 500).
    length, mass : float
        Every bar's length (m, > 0) and mass (kg, >= 0).
    theta0 : float
        The initial angle of every bar (rad from +x; -pi/2 hangs straight down).
    name : str, optional
        The model's name (default ``chain<n>``).

    Raises
    ------
    ValueError
        On a count, length or mass out of range.
    """
    if not isinstance(n, int) or not 1 <= n <= 500:
        raise ValueError(f"a chain has 1 to 500 links; got {n!r}")
    if not (float(length) > 0 and float(mass) >= 0):
        raise ValueError(f"length must be > 0 and mass >= 0; got {length!r}, {mass!r}")
    name = name or f"chain{n}"
    lines = [
        f"# A planar chain of {n} slender bars of {float(length):g} m and {float(mass):g} kg, "
        "pinned end to end, the first to the ground.",
        f'name = "{name}"',
        f'description = "planar {n}-link pendulum chain of slender bars"',
        "ground = { O = [0, 0] }",
        "joints = [",
        '  { a = "ground.O", b = "link1.A" },',
    ]
    lines += [f'  {{ a = "link{k}.B", b = "link{k + 1}.A", name = "J{k + 1}" }},'
              for k in range(1, n)]
    lines += ["]", "", "[bodies]"]
    lines += [f'link{k} = {{ mass = {float(mass)!r}, inertia = "slender", points = '
              f'{{ A = [0, 0], B = [{float(length)!r}, 0] }} }}' for k in range(1, n + 1)]
    lines += ["", "[initial.default]"]
    lines += [f"link{k}_theta = {float(theta0)!r}" for k in range(1, n + 1)]
    return "\n".join(lines) + "\n"


def write_chain(path, n: int, **options) -> Path:
    """Write :func:`chain_toml` of `n` links to `path`; returns the path."""
    path = Path(path)
    path.write_text(chain_toml(n, **options))
    return path
