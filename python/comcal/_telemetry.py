"""The telemetry CSV (docs/telemetry-format.md) as arrays and back, so that
``comcal.estimate`` takes either a file or the columns of one."""

import math
import os

import numpy as np

MAGIC = "# comcal-telemetry v1"
# Words, not numbers: kept as lists of str.
_WORDS = ("craft", "mode")
# Whole numbers: written back as integers (an empty cell is NaN).
_WHOLE = ("seq", "t_ns", "valid", "command_flags")


def _is_word(name):
    return name in _WORDS or name.startswith("flown_")


def read_telemetry_csv(path):
    """A telemetry CSV as a dict: ``scenario_toml`` (the header's scenario),
    ``truth_com_offset_um`` (or None: a file from flight), and ``columns``
    (name to array in the file's order: ``craft``, ``mode`` and
    ``flown_*`` as lists of str, ``seq``, ``t_ns`` and ``valid`` as int64,
    the rest float64 with NaN for an empty cell)."""
    scenario, truth, names, rows = [], None, None, []
    with open(path, encoding="utf-8") as f:
        first = f.readline().rstrip("\n")
        if first != MAGIC:
            from .errors import TelemetryError

            raise TelemetryError(f"{os.fspath(path)} line 1: expected '{MAGIC}'")
        for line in f:
            line = line.rstrip("\n")
            if line.startswith("# scenario: "):
                scenario.append(line[len("# scenario: "):])
            elif line.startswith("# truth_com_offset_um: "):
                truth = [float(x) for x in line.split(": ", 1)[1].split(",")]
            elif line.startswith("#"):
                continue
            elif names is None:
                names = line.split(",")
            elif line:
                rows.append(line.split(","))
    columns = {}
    for k, name in enumerate(names or []):
        cells = [r[k] if k < len(r) else "" for r in rows]
        if _is_word(name):
            columns[name] = cells
        elif name in ("seq", "t_ns", "valid"):
            columns[name] = np.array([int(c) for c in cells], dtype=np.int64)
        else:
            columns[name] = np.array(
                [float(c) if c else math.nan for c in cells], dtype=np.float64
            )
    return {
        "scenario_toml": "\n".join(scenario) + "\n",
        "truth_com_offset_um": truth,
        "columns": columns,
    }


def _cell(name, v):
    if _is_word(name):
        return str(v)
    x = float(v)
    if math.isnan(x):
        return ""
    if name in _WHOLE:
        return str(int(v))
    # repr is the shortest round-trip form: the same bits parse back.
    return repr(x)


def write_telemetry_csv(path, telemetry):
    """Write ``telemetry`` (the dict ``read_telemetry_csv`` gives; the
    scenario as ``scenario_toml`` text or as ``scenario``, a name or a
    dict) as a telemetry CSV that ``comcal estimate`` reads. The columns
    go in the dict's order, which must be the format's."""
    from . import scenario_to_toml

    text = telemetry.get("scenario_toml")
    if text is None:
        text = scenario_to_toml(telemetry["scenario"])
    columns = telemetry["columns"]
    names = list(columns)
    lengths = {len(columns[n]) for n in names}
    if len(lengths) > 1:
        from .errors import TelemetryError

        raise TelemetryError(
            "telemetry columns of different lengths: "
            + ", ".join(f"{n} {len(columns[n])}" for n in names)
        )
    n_rows = lengths.pop() if lengths else 0
    with open(path, "w", encoding="utf-8") as f:
        f.write(MAGIC + "\n")
        truth = telemetry.get("truth_com_offset_um")
        if truth is not None:
            f.write("# truth_com_offset_um: " + ",".join(repr(float(x)) for x in truth) + "\n")
        for line in text.rstrip("\n").split("\n"):
            f.write("# scenario: " + line + "\n")
        f.write(",".join(names) + "\n")
        for i in range(n_rows):
            f.write(",".join(_cell(n, columns[n][i]) for n in names) + "\n")
