"""Parameters: the schema, scenario files and each node's configuration.

- `scenario`: loading ROS 2 parameter files into validated scenarios;
- `config`: one frozen, validated configuration per node;
- `schema`: the parameter schema (ParamSpec, PARAMETERS);
- `updates`: validating parameter updates of running nodes.
"""
