"""What became of each droplet. Every droplet gets exactly one of these codes."""

LANDED = 0  #: reached the bed (y = 0) within its time limit
NOT_LANDED = 1  #: still in the air when the run ended
LEFT_DOMAIN = 2  #: went farther from the origin than numerics.domain_radius
FAILED = 3  #: could not be integrated (non-finite state, step size underflow, too many steps)
RELEASED_BELOW_BED = 4  #: the dispenser was at y <= 0 when it released the droplet

#: Why a droplet gets FAILED, in the words the messages use.
FAILED_CAUSES = ("a state that became non-finite, a landing too hot to follow on the bed, "
                 "more than numerics.max_steps steps, or with contact.capture = rest a sinking "
                 "through the bed: raise contact.stiffness, or contact.youngs_modulus for "
                 "contact.law = hertz")

NAMES = {
    LANDED: "landed",
    NOT_LANDED: "not landed in time",
    LEFT_DOMAIN: "left the domain",
    FAILED: "integration failed",
    RELEASED_BELOW_BED: "released below the bed",
}

#: What to change when no droplet lands and most end with the code, for the messages
#: (a failed one's causes are FAILED_CAUSES, which their own warning gives).
REMEDIES = {
    NOT_LANDED: "give them longer to fall (numerics.settling_time)",
    LEFT_DOMAIN: "widen numerics.domain_radius (m, about the origin)",
    RELEASED_BELOW_BED: "raise the dispenser: arm.base, arm.link_lengths or "
                        "arm.initial_angles put it at y <= 0",
}
