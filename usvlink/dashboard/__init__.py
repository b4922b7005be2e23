"""The operator's terminal dashboard (rich): a snapshot model, pure renderers, live I/O."""
