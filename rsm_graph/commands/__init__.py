"""One module per `rsm-graph` sub-command (see rsm_graph/cli.py for the contract)."""
