"""rosbag2 MCAP bag layout: where a bag's MCAP file is, the run-information record, BagError.

A bag is a directory laid out as ``ros2 bag record -s mcap`` lays it out::

    BAG/metadata.yaml          rosbag2_bagfile_information, version 9
    BAG/<BAG name>_0.mcap      MCAP, profile ros2, chunked (zstd), with summary

Every channel has message encoding ``cdr`` and a schema of encoding ``ros2msg``
(:mod:`heli_control.recording.bag_schemas`); the channel metadata holds the offered QoS profiles
(:mod:`heli_control.recording.bag_qos`) and the RIHS01 type hash. The bag is written by
:mod:`heli_control.recording.bag_writer`, read by :mod:`heli_control.recording.bag_reader`,
described by :mod:`heli_control.recording.bag_metadata` and mended by
:mod:`heli_control.recording.bag_repair`; the ``heli_bag`` command is
:mod:`heli_control.tools.heli_bag`.
"""

from __future__ import annotations

from pathlib import Path

import yaml

#: MCAP metadata record (and metadata.yaml custom_data prefix) for run information.
RUN_METADATA = "heli_sil"


class BagError(RuntimeError):
    """A bag cannot be written, read or repaired; the text says why."""


def mcap_name(bag_dir: Path) -> str:
    return f"{Path(bag_dir).name}_0.mcap"


def mcap_path_of(bag: str | Path) -> Path:
    """The MCAP file of a bag directory (or the file itself)."""
    bag = Path(bag)
    if bag.is_file():
        return bag
    if not bag.is_dir():
        raise BagError(f"no bag at {bag}")
    meta = bag / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [bag / Path(p).name for p in info.get("relative_file_paths", [])]
            if len(files) == 1 and files[0].is_file():
                return files[0]
        except (yaml.YAMLError, KeyError, TypeError):
            pass
    files = sorted(p for p in bag.glob("*.mcap"))
    if not files:
        raise BagError(f"no .mcap file in {bag}")
    if len(files) > 1:
        raise BagError(f"{bag} holds several .mcap files ({', '.join(p.name for p in files)}); "
                       f"only one-file bags are supported")
    return files[0]
