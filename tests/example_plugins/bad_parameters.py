"""A broken plugin: it declares a number without bounds."""
import uavsim


@uavsim.hookimpl
def uavsim_addparameters(parameters):
    parameters.add("random-walk", "speed", "float", 1.0, "cells per slot")
