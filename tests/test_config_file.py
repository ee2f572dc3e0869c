from __future__ import annotations

import pytest

from fallguard.config_file import dataclass_from_table, read_toml
from fallguard.errors import InputError
from fallguard.fusion.fuse import FusionConfig
from fallguard.pipeline import PipelineConfig


def test_read_toml_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match=r"missing\.toml: rules file not found"):
        read_toml(tmp_path / "missing.toml", "rules file")
    bad = tmp_path / "bad.toml"
    bad.write_text("[depth\nx = 1\n")
    with pytest.raises(InputError, match=r"bad\.toml: cannot read the config file"):
        read_toml(bad)


def test_table_overrides_with_type_checks():
    cfg = dataclass_from_table(
        FusionConfig,
        {"max_distance_m": 1, "extent_categories": ["furniture", "person"]},
        "user.toml",
        "fusion",
    )
    assert cfg.max_distance_m == 1.0 and isinstance(cfg.max_distance_m, float)
    assert cfg.extent_categories == ("furniture", "person")
    assert cfg.min_box_overlap == FusionConfig().min_box_overlap
    with pytest.raises(InputError, match=r"user\.toml: unknown \[fusion\] key\(s\) max_dist"):
        dataclass_from_table(FusionConfig, {"max_dist": 1.0}, "user.toml", "fusion")
    with pytest.raises(InputError, match=r"\[fusion\] max_distance_m must be float, got 'far'"):
        dataclass_from_table(FusionConfig, {"max_distance_m": "far"}, "user.toml", "fusion")
    with pytest.raises(InputError, match=r"max_distance_m must be float, got True"):
        dataclass_from_table(FusionConfig, {"max_distance_m": True}, "user.toml", "fusion")


def test_pipeline_config_file_checks_every_table(tmp_path):
    p = tmp_path / "fallguard.toml"
    p.write_text(
        '[pipeline]\nmap_file = "map.yaml"\n[naming]\nmax_objects = 3\n[depth]\n'
        "min_object_height_m = 0.03\n"
    )
    cfg = PipelineConfig.from_file(p)
    assert cfg.map_file == str(tmp_path / "map.yaml")  # relative to the file
    assert cfg.naming.max_objects == 3 and cfg.depth.min_object_height_m == 0.03
    p.write_text("[naming]\nmax_objects = 'five'\n")
    with pytest.raises(InputError, match=r"\[naming\] max_objects must be int"):
        PipelineConfig.from_file(p)
    p.write_text("[pipeline]\nmap_file = 3\n")
    with pytest.raises(InputError, match=r"\[pipeline\] map_file must be a string"):
        PipelineConfig.from_file(p)
