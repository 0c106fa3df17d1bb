"""A plugin that declares a key checked against another key of its table (epsilon_min <= epsilon).

It shows the declaration of a cross-key rule: ``relation(value, table)`` sees the whole
table, declared defaults and the shared ``[learning]`` keys included.
"""
import uavsim


@uavsim.hookimpl
def uavsim_addparameters(parameters):
    parameters.add("q-learning", "epsilon_floor", "float", 0.0, "exploration never falls below this", low=0, high=1,
                   interval=True, shared="learning",
                   relation=lambda v, table: None if v <= table["epsilon"] else "must not exceed epsilon")
