package com.kuka.roboticsAPI.geometricModel;

/** Stub: KST PreciseHandGuiding: {@code World.Current.getRootFrame()}. */
public class World {
    public static final World Current = null;

    public ObjectFrame getRootFrame() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
