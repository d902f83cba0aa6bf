"""Dataset adapters: raw files -> pasmap records. One module per dataset."""

from pasmap.datasets.dut import load_dut  # noqa: F401
from pasmap.datasets.jaad import load_jaad  # noqa: F401
