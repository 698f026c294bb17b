"""The link to a board: ports and discovery, the Device (connection and reconnects, dispatch and
subscriptions, requests and parameters), clock sync, the registry of running virtual boards and the
host copies of a board's configuration. May import: protocol, errors."""
