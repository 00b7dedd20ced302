"""Proposer specs of `tograsp bench proposers`: a backend name with optional settings."""

from __future__ import annotations

import pytest

from tograsp.backends import parse_backend_spec, split_backend_specs
from tograsp.core.errors import InputError


def test_specs_split_on_commas_outside_brackets_and_read_toml_values():
    specs = split_backend_specs('antipodal, contact_graspnet[width_source="network";local_regions=false],x[a=1,b=2]')
    assert specs == ("antipodal", 'contact_graspnet[width_source="network";local_regions=false]', "x[a=1,b=2]")
    assert parse_backend_spec(specs[0]) == ("antipodal", {})
    assert parse_backend_spec(specs[1]) == ("contact_graspnet", {"width_source": "network", "local_regions": False})


@pytest.mark.parametrize("bad", ["[a=1]", "cgn[a=1", "cgn[a=]"])
def test_malformed_specs_are_refused(bad):
    with pytest.raises(InputError):
        parse_backend_spec(bad)
