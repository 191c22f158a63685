"""dtdc_twin: a MuJoCo digital twin of a hydraulic excavator arm under discrete-time TDC."""

__version__ = "0.1.0"
