"""agents.machine: the CPU kind recorded in a run's summary.json."""

from agents import machine

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
flags\t\t: fpu vme

processor\t: 1
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: Other CPU
"""


def test_parse_cpuinfo_reads_the_first_processor_with_family_and_model():
    assert machine.parse_cpuinfo(CPUINFO) == "AMD EPYC (family 26 model 2)"


def test_parse_cpuinfo_without_family_or_name():
    assert machine.parse_cpuinfo("processor\t: 0\nmodel name\t: ARM thing\n") == "ARM thing"
    assert machine.parse_cpuinfo("processor\t: 0\nBogoMIPS\t: 50.00\n") is None
    assert machine.parse_cpuinfo("") is None


def test_cpu_kind_falls_back_when_cpuinfo_is_unreadable(monkeypatch, tmp_path):
    monkeypatch.setattr(machine, "CPUINFO", str(tmp_path / "missing"))
    monkeypatch.setattr(machine.platform, "processor", lambda: "")
    monkeypatch.setattr(machine.platform, "machine", lambda: "x86_64")
    assert machine.cpu_kind() == "x86_64"
