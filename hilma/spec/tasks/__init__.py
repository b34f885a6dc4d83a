"""Task specs, one module per task kind; the task registry (hilma.registry) lists them."""
