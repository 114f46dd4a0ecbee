"""The live service: the loop, its functional core (pipeline) and its sinks."""
