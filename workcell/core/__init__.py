"""The base layer: errors, the scenario's schema, output helpers, the simulation client; imports no other workcell room."""
