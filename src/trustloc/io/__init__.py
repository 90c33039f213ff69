"""Real measurements in and out: the measurement log format and readers for real layouts.

The measurement log (format version 1)
--------------------------------------
One row per received message (one range and/or one RSSI from one anchor to one target):
a *long* table, written as CSV (comma separated, one header line) or Parquet (pyarrow).

==================  =========  ==========================================================
column              required   meaning
==================  =========  ==========================================================
``t_s``             yes        receive time, seconds, on the recording's own clock (any
                               epoch, e.g. Unix time; never reset by trustloc)
``target_id``       yes        the receiving target (string)
``anchor_id``       yes        the transmitting anchor (string)
``anchor_x_m``      yes [1]_   broadcast anchor position, local Cartesian frame, m
``anchor_y_m``      yes [1]_
``anchor_z_m``      yes [1]_
``range_m``         [2]_       measured range (time of flight), m, any finite value
``rssi_dbm``        [2]_       received signal strength, dBm
``anchor_sigma_m``  no         the anchor's claimed position-error std σ_p, m, >= 0
==================  =========  ==========================================================

.. [1] or geodetic: ``lat_deg``, ``lon_deg`` (WGS-84 degrees) and ``alt_m`` (ellipsoidal
   height, m) instead of the three Cartesian columns. They are converted to a local
   East-North-Up frame with pymap3d; the ENU origin (by default the first row's anchor) is
   recorded in :attr:`MeasurementLog.origin` and written with the log.
.. [2] at least one of ``range_m`` and ``rssi_dbm`` must be present as a column; a row must
   carry at least one of them.

Rules, each applied and counted in :attr:`MeasurementLog.report` (never silently):

* a negative range is kept as measured (an offset-corrected UWB range or additive noise near
  an anchor gives one; the estimators accept it, see :mod:`trustloc.estimators`);
* extra columns are ignored (``extra_columns``: their names);
* column names are taken verbatim (``#`` inside a name is part of it, not a comment);
* a blank cell in a required field skips the row (``skipped_blank``); a blank optional cell
  means "absent";
* rows with fewer fields than the header (trailing summary lines such as
  ``Distance Mean,10.08``) are skipped (``skipped_short``); blank lines are skipped;
  lines of NUL bytes (the padding of a truncated recording) are skipped (``nul_lines``),
  NUL bytes inside a data line are an error;
* rows out of time order are sorted (stable; ``sorted_rows`` counts rows that moved);
  rows with the same ``(t_s, target_id, anchor_id)`` are merged into one (range and RSSI
  averaged; ``merged_duplicates``);
* lost and invalid values (what real logs contain) are dropped per value and counted in
  ``report["dropped"]`` as ``"<reason> <column>": n`` (per file too, for the readers of
  several files): a NaN/±inf (``-inf`` dBm is a lost signal; ``1e400`` overflows) is
  ``non-finite``; a value outside :data:`trustloc.io.log.VALUE_LIMITS` (an RSSI sentinel
  such as -999 dBm, a range beyond 10 km or below -5 m, a negative sigma, a latitude
  beyond ±90 or a longitude beyond ±180, a coordinate beyond 1e9 m) is
  ``implausible``. The row keeps its other valid fields; a row that loses its time or an
  anchor coordinate, or has neither a range nor an RSSI left, is skipped
  (``skipped_dropped``). ``localize`` prints the counts ("dropped 3 non-finite rssi_dbm");
* text that is not a number, a missing required column and an unreadable file raise
  :class:`~trustloc.errors.MeasurementFormatError` with the file, the 1-based line and the
  problem (the only hard errors).

A CSV log may start with one metadata line ``#trustloc-log {JSON}`` (written by
:func:`write_log`; it records ``format_version`` and the ENU ``origin``); Parquet keeps the
same JSON in the schema metadata under ``trustloc``.

Readers (``trustloc localize INPUT --format F``): ``log`` (this format, CSV or Parquet by
extension), ``hanyang-uwb`` (a case folder of per-anchor rostopic CSV exports),
``csv`` (any delimited file with a column mapping), ``rosbag`` (ROS 1 ``.bag`` or ROS 2
bag folders through the pure-Python ``rosbags`` library), and, for ``trustloc calibrate``,
``hanyang-static`` (a folder of ``<d>m.csv`` files at known distances).
"""

from __future__ import annotations

LOG_COLUMNS = ("t_s", "target_id", "anchor_id", "anchor_x_m", "anchor_y_m", "anchor_z_m",
               "range_m", "rssi_dbm", "anchor_sigma_m")
GEODETIC_COLUMNS = ("lat_deg", "lon_deg", "alt_m")
FORMAT_VERSION = 1
