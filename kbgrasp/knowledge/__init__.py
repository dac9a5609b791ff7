"""The knowledge base: collection and the SQLite store."""
