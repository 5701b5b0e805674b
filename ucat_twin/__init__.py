"""ucat-twin: a MuJoCo digital twin of the U-CAT four-fin underwater robot.

Fault-tolerant control allocation after Remmas, Chemori, Kruusmaa (Ocean Engineering 285, 2023).
"""

__version__ = "0.1.0"
