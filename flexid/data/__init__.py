"""The HDF5 recording contract (docs/data-format.md): types, read, write, validate, import."""

from flexid.data.importer import (ColumnMap, import_files, import_text, parse_column_map, parse_rows, read_mat,
                                  read_table)
from flexid.data.io import (atomic_h5, atomic_path, check_input, file_sha256, read, read_attr, read_scope, read_text,
                            validate_file, write)
from flexid.data.model import (FORMAT_VERSION, KINDS, Experiment, Parameter, Recording, Segments, Signal)

__all__ = [
    "FORMAT_VERSION", "KINDS", "Experiment", "Parameter", "Recording", "Segments", "Signal",
    "read", "write", "validate_file", "atomic_h5", "atomic_path", "file_sha256", "read_attr", "check_input",
    "read_text", "read_scope",
    "ColumnMap", "import_files", "import_text", "parse_column_map", "parse_rows", "read_mat", "read_table",
]
