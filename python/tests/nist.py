"""The NIST StRD nonlinear regression problems (../shared/data/nist), as src/nist/ holds them:
``load(path)`` gives the data, both starts and the certified values; ``MODELS`` the model
functions f(b, x) (Nelson's is of log y)."""

from pathlib import Path

import numpy as np

PI = np.pi


def _rat33(b, x):
    return (b[0] + b[1] * x + b[2] * x**2 + b[3] * x**3) / (1 + b[4] * x + b[5] * x**2 + b[6] * x**3)


def _enso(b, x):
    w = 2 * PI * x
    return (b[0] + b[1] * np.cos(w / 12) + b[2] * np.sin(w / 12) + b[4] * np.cos(w / b[3])
            + b[5] * np.sin(w / b[3]) + b[7] * np.cos(w / b[6]) + b[8] * np.sin(w / b[6]))


MODELS = {
    "Misra1a": lambda b, x: b[0] * (1 - np.exp(-b[1] * x)),
    "BoxBOD": lambda b, x: b[0] * (1 - np.exp(-b[1] * x)),
    "Chwirut1": lambda b, x: np.exp(-b[0] * x) / (b[1] + b[2] * x),
    "Chwirut2": lambda b, x: np.exp(-b[0] * x) / (b[1] + b[2] * x),
    **{f"Lanczos{k}": (lambda b, x: b[0] * np.exp(-b[1] * x) + b[2] * np.exp(-b[3] * x)
                       + b[4] * np.exp(-b[5] * x)) for k in (1, 2, 3)},
    **{f"Gauss{k}": (lambda b, x: b[0] * np.exp(-b[1] * x) + b[2] * np.exp(-((x - b[3]) / b[4]) ** 2)
                     + b[5] * np.exp(-((x - b[6]) / b[7]) ** 2)) for k in (1, 2, 3)},
    "DanWood": lambda b, x: b[0] * x ** b[1],
    "Misra1b": lambda b, x: b[0] * (1 - (1 + b[1] * x / 2) ** -2),
    "Kirby2": lambda b, x: (b[0] + b[1] * x + b[2] * x**2) / (1 + b[3] * x + b[4] * x**2),
    "Hahn1": _rat33,
    "Thurber": _rat33,
    "Nelson": lambda b, x: b[0] - b[1] * x[:, 0] * np.exp(-b[2] * x[:, 1]),
    "MGH17": lambda b, x: b[0] + b[1] * np.exp(-x * b[3]) + b[2] * np.exp(-x * b[4]),
    "Misra1c": lambda b, x: b[0] * (1 - (1 + 2 * b[1] * x) ** -0.5),
    "Misra1d": lambda b, x: b[0] * b[1] * x / (1 + b[1] * x),
    "Roszman1": lambda b, x: b[0] - b[1] * x - np.arctan(b[2] / (x - b[3])) / PI,
    "ENSO": _enso,
    "MGH09": lambda b, x: b[0] * (x**2 + x * b[1]) / (x**2 + x * b[2] + b[3]),
    "Rat42": lambda b, x: b[0] / (1 + np.exp(b[1] - b[2] * x)),
    "MGH10": lambda b, x: b[0] * np.exp(b[1] / (x + b[2])),
    "Eckerle4": lambda b, x: (b[0] / b[1]) * np.exp(-0.5 * ((x - b[2]) / b[1]) ** 2),
    "Rat43": lambda b, x: b[0] / (1 + np.exp(b[1] - b[2] * x)) ** (1 / b[3]),
    "Bennett5": lambda b, x: b[0] * (b[1] + x) ** (-1 / b[2]),
}


def load(path):
    """``(name, x, y, starts, certified, certified_rss)`` of one ``.dat`` file."""
    path = Path(path)
    lines = path.read_text().splitlines()
    params, rss, data_at = [], None, None
    for i, line in enumerate(lines):
        parts = line.split()
        if len(parts) >= 5 and parts[0].startswith("b") and parts[1] == "=" and parts[0][1:].isdigit():
            params.append([float(v) for v in parts[2:6]])
        elif line.startswith("Residual Sum of Squares:"):
            rss = float(parts[-1])
        elif line.startswith("Data:") and len(parts) > 1 and parts[1] == "y":
            data_at = i
    rows = np.array([[float(v) for v in l.split()] for l in lines[data_at + 1:] if l.strip()])
    y, x = rows[:, 0], rows[:, 1:]
    if x.shape[1] == 1:
        x = x[:, 0]
    p = np.array(params)
    name = path.stem
    if name == "Nelson":
        y = np.log(y)
    return name, x, y, (p[:, 0], p[:, 1]), p[:, 2], rss


def lre(value, certified):
    """The log relative error: the number of digits that agree."""
    if value == certified:
        return 15.0
    d = abs(value - certified) / (abs(certified) if certified != 0 else 1.0)
    return min(15.0, -np.log10(d)) if d > 0 else 15.0
