"""The HTTP layer: app factory, routers, schemas, errors, table cache and build runner."""
