"""The kind of CPU a run trained on, as recorded in its summary.json.

CPU time per step differs ~4.5x between the CPU kinds that trained the shipped agents (AMD
EPYC Zen 1 against Zen 5, docs/measurements.md), so a cost is only comparable within one
kind. On Linux the kind is the vendor's model name with its family and model numbers (the
numbers tell CPU generations apart where virtual machines report a generic model name);
elsewhere it is `platform.processor()`."""

import platform

CPUINFO = "/proc/cpuinfo"


def parse_cpuinfo(text):
    """The first processor's kind from /proc/cpuinfo text: 'MODEL NAME (family F model M)';
    'MODEL NAME' where family or model is missing; None where there is no model name."""
    fields = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block only
            continue
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name")
    if not name:
        return None
    family, model = fields.get("cpu family"), fields.get("model")
    if family and model:
        return f"{name} (family {family} model {model})"
    return name


def cpu_kind():
    """This machine's CPU kind (str): see the module docstring; 'unknown' if nothing says."""
    try:
        with open(CPUINFO, encoding="utf-8", errors="replace") as f:
            kind = parse_cpuinfo(f.read())
    except OSError:
        kind = None
    return kind or platform.processor() or platform.machine() or "unknown"
