"""Wire messages of agv-nav: frozen msgspec Structs, key expressions, codec."""
