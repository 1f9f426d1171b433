# All capability maps a capability-map server has loaded (published latched, transient-local).

CapabilityMapMetadata[] maps
