"""Human-corrected experience (Hi-RAGrasp 2.4-2.7): records, embedders, SQLite store, retrieval, corrections."""
