"""Interoperability: LeRobot datasets both ways (`lerobot_export`, `lerobot_import`) and the Rerun viewer
(`rerun_view`). docs/interop.md maps the episode format onto LeRobot's v3.0 layout."""
