"""The bound machine: a machine file loaded, validated and bound to its FMUs."""
