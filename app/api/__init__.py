"""HTTP layer: dependencies and routers (routes → services → repositories)."""
