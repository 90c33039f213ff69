"""ROS 2 bags as a Humble recorder writes them (issue 19, item 4): sqlite3, no stored message
definitions, the dataset's custom ``Anchor.msg``. Read with the distro's type store and the
``.msg`` given by ``--msg``; the track equals the case folder's."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from trustloc.cli import main  # noqa: E402
from trustloc.errors import ConfigError  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Hanyang UWB data not present")
CASE = "LOS_Trajectory_A_Case_1"
MSG = DATA / "authors-scripts" / "Anchor.msg"
TYPE = "localizer_dwm1001/msg/Anchor"


def humble_bag(dest: Path, case: Path, *, distro_in_db: bool = True) -> Path:
    """A Humble-style bag of a case folder's anchor exports: rosbags writes a version-8 bag,
    then its stored definitions are removed as Humble never wrote them (metadata version 5,
    no ``message_definitions`` table, no type hashes, the distro only in ``schema``)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from trustloc.io.log import read_table
    from trustloc.io.readers import hanyang_anchor_files

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(MSG.read_text(), TYPE))
    Anchor, Time = store.types[TYPE], store.types["builtin_interfaces/msg/Time"]
    with Writer(dest, version=8) as w:
        for f in hanyang_anchor_files(case):
            tab = read_table(f, ",")
            c = w.add_connection(f"/dwm1001/anchor{f.stem[1:]}", TYPE, typestore=store)
            for row in tab.rows:
                recv, stamp = int(row[0]), int(row[1])
                m = Anchor(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), id=row[2],
                           x=float(row[3]), y=float(row[4]), z=float(row[5]),
                           distanceFromTag=float(row[6]), rssi=float(row[7]),
                           rssi_fp=float(row[8]))
                w.write(c, recv, store.serialize_cdr(m, TYPE))
    meta = dest / "metadata.yaml"
    text = meta.read_text().replace("version: 8", "version: 5")
    text = "\n".join(ln for ln in text.splitlines()
                     if "ros_distro" not in ln and "custom_data" not in ln
                     and "type_description_hash" not in ln and "RIHS01" not in ln) + "\n"
    meta.write_text(text)
    db = next(dest.glob("*.db3"))
    con = sqlite3.connect(db)
    con.execute("DROP TABLE message_definitions")
    con.execute("DROP TABLE metadata")
    con.execute("ALTER TABLE topics DROP COLUMN type_description_hash")
    if distro_in_db:
        con.execute("UPDATE schema SET ros_distro = 'humble', schema_version = 3")
    else:
        con.execute("DROP TABLE schema")
    con.commit()
    con.close()
    return dest


@needs_data
def test_humble_bag_with_msg_gives_the_case_track(tmp_path, capsys):
    case = DATA / "dynamic" / CASE
    bag = humble_bag(tmp_path / "bag", case)
    assert main(["localize", str(bag), "--format", "rosbag", "--out", str(tmp_path / "o"),
                 "--no-plot", "--method", "ekf-h", "--height", "1"]) == 1
    err = capsys.readouterr().err
    assert f"message type {TYPE} is not known: give its .msg file with --msg" in err
    assert main(["localize", str(bag), "--format", "rosbag", "--msg", str(MSG),
                 "--out", str(tmp_path / "bag_out"), "--no-plot", "--no-truth",
                 "--method", "ekf-h", "--height", "1"]) == 0
    assert main(["localize", str(case), "--format", "hanyang-uwb", "--no-truth",
                 "--out", str(tmp_path / "case_out"), "--no-plot"]) == 0
    a = np.genfromtxt(tmp_path / "bag_out" / "track.csv", delimiter=",", skip_header=1,
                      usecols=(0, 1, 2, 3))
    b = np.genfromtxt(tmp_path / "case_out" / "track.csv", delimiter=",", skip_header=1,
                      usecols=(0, 1, 2, 3))
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, atol=1e-5, equal_nan=True)
    meta = json.loads((tmp_path / "bag_out" / "meta.json").read_text())
    assert meta["log"]["rows"] == sum(1 for _ in open(case / "A3.csv")) - 1 + sum(
        sum(1 for _ in open(case / f"A{k}.csv")) - 1 for k in (5, 9, 12))


@needs_data
def test_bag_without_distro_asks_for_ros_distro(tmp_path):
    from trustloc.io.readers import read_rosbag

    bag = humble_bag(tmp_path / "bag", DATA / "dynamic" / CASE, distro_in_db=False)
    with pytest.raises(ConfigError, match="--ros-distro"):
        read_rosbag(bag)
    log = read_rosbag(bag, ros_distro="humble", msg_paths=[MSG.parent])   # a folder works
    assert len(log) > 1000 and log.anchors()
