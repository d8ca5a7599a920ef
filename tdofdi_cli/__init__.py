"""tdofdi: fault detection and isolation for industrial robot arms from recorded logs.

The method is the discrete-time time-delayed observer of F. Caccavale, P. Chiacchio and
I. D. Walker, "A time-delayed observer for fault detection and isolation in industrial
robots", Robotica 24 (2006). Equation numbers in the code are the paper's.

Layout: ``model`` (nominal Pinocchio model), ``observer`` (eqs. 12-32), ``logs`` (readers),
``simulate`` (closed-loop plant), ``calibrate``/``detect`` (thresholds, verdicts),
``report``/``plot`` (renderers), ``cli`` (the thin click shell; nothing else imports click).
"""

__version__ = "0.1.0"
