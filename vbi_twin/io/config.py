"""The functions of :mod:`vbi_twin.io.config_files` under the import path `vbi_twin.io.config`."""

from vbi_twin.io.config_files import (  # noqa: F401 - re-exported
    apply_overrides, dump_yaml, from_dict, from_params, load_config, load_dict, parse_value,
    to_dict, to_params)
