"""nuPlan-format maps: the in-memory layer model, GeoPackage IO and the map API."""
