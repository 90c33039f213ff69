"""Drone Remote ID (ASTM F3411 / ASD-STAN prEN 4709-002, "Open Drone ID") broadcasts.

In deployment, Remote ID is exactly the paper's *broadcast position* (Sec. III): every
drone broadcasts who it is and where it claims to be, over Wi-Fi and Bluetooth, unsigned in
practice and trivially spoofed. This package reads real captures of those broadcasts and
rates how plausible each sender's claims are.

* :mod:`trustloc.remoteid.decode` — captures (pcap / pcapng) to messages: the transports
  (Wi-Fi Beacon vendor element, Wi-Fi NAN service discovery, Bluetooth 4 legacy and
  Bluetooth 5 long-range advertisements), the 25-byte messages and message packs decoded
  from the published layout.
* :mod:`trustloc.remoteid.raw` — the raw-byte fast path: pcap/pcapng reading and framing
  without scapy, with a signature pre-check that drops other traffic first (scapy's
  framing is the test suite's reference).
* :mod:`trustloc.remoteid.encode` — the inverse for the 25-byte messages (test fixtures and
  synthetic captures).
* :mod:`trustloc.remoteid.screen` — plausibility screening of the claimed tracks against
  RSSI-implied ranges at receivers of known position, with TAD's reputation (``alg:TDAD``).

The optional dependency scapy (extra ``remoteid``) is imported only by live capture
(``trustloc monitor --iface``).
"""

from __future__ import annotations

__all__ = ["decode", "encode", "raw", "screen"]
