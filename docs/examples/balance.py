"""A control law of one's own: V = k . (angle, angle rate, x - r, cart velocity) on each axis."""


class Balance:
    parameters = {  # name: (default, unit, description)
        "k_angle": (600.0, "", "gain on psi and vartheta [V/rad]"),
        "k_rate": (100.0, "", "gain on their rates [V s/rad]"),
        "k_position": (200.0, "", "gain on x - r_x and y - r_y [V/m]"),
        "k_velocity": (150.0, "", "gain on the cart's velocities [V s/m]"),
        "tau": (0.01, "s", "time constant of the filtered cart velocities"),
    }

    def reset(self):
        self.t, self.frames, self.frame, self.since = 0.0, 0, (0.0, 0.0), 0.0
        self.rates, self.cart, self.velocity = (0.0, 0.0), None, [0.0, 0.0]

    def step(self, psi, vartheta, x, y, r_x, r_y, h):
        self.t += h
        if (psi, vartheta) != self.frame:  # a new camera frame: the rates over the last one
            if self.frames > 0:  # (not over the first, from the zeros before it)
                elapsed = self.t - self.since
                self.rates = ((psi - self.frame[0]) / elapsed, (vartheta - self.frame[1]) / elapsed)
            self.frames, self.frame, self.since = self.frames + 1, (psi, vartheta), self.t
        last, a = self.cart or (x, y), h / (self.tau + h)  # low-pass of the differences
        for i, now in enumerate((x, y)):
            self.velocity[i] += a * ((now - last[i]) / h - self.velocity[i])
        self.cart = (x, y)
        k_a, k_r, k_p, k_v = self.k_angle, self.k_rate, self.k_position, self.k_velocity
        V_x = k_a * psi + k_r * self.rates[0] + k_p * (x - r_x) + k_v * self.velocity[0]
        V_y = k_a * vartheta + k_r * self.rates[1] + k_p * (y - r_y) + k_v * self.velocity[1]
        return V_x, V_y
