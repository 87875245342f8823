"""The service's endpoints, one router module per group (``app.ROUTERS`` includes them)."""
