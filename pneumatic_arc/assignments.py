"""``NAME=VALUE`` on the command line: one reader for every value the CLI takes that way.

``--set`` (simulate, replay), ``--bridge-param`` (experiment), ``--plant-variant`` and ``--weight``
(tune) read their values as YAML 1.2 reads a scalar (ruamel.yaml, as the scenario loader and the
parameter files do): ``3e5``, ``1e-6`` and ``+1e3`` are numbers, ``5`` an integer, ``true`` a
boolean, anything else a string. PyYAML's YAML 1.1 reads ``3e5`` as a string, which is why it is
not used here. The value is then checked by the rule of the parameter it sets
(:func:`plant_sim.param_spec.check_value`).
"""

from __future__ import annotations

from typing import Any

from plant_sim.param_spec import ParameterError


def read_value(text: str, *, what: str = 'a value') -> Any:
    """``text`` as YAML 1.2 reads it; ParameterError naming ``what`` when it is empty or not YAML."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    if not text.strip():
        msg = f'{what} is empty; write a number, true or false, or a string.'
        raise ParameterError(msg)
    try:
        return YAML(typ='safe', pure=True).load(text)
    except YAMLError as exc:
        problem = str(getattr(exc, 'problem', '') or 'not a YAML value').strip()
        msg = f'{what}: {text!r} cannot be read ({problem}).'
        raise ParameterError(msg) from None


def read_assignment(pair: str, flag: str) -> tuple[str, Any]:
    """``NAME=VALUE`` as (NAME, the value read by :func:`read_value`); ParameterError naming ``flag``."""
    name, sep, text = pair.partition('=')
    name = name.strip()
    if not sep or not name:
        msg = f'{flag} takes NAME=VALUE, not {pair!r}.'
        raise ParameterError(msg)
    return name, read_value(text, what=f'{flag} {name}=')
