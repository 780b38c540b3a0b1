package com.kuka.roboticsAPI.geometricModel.math;

/** Stub: KST: {@code XyzAbcTransformation.ofRad(x, y, z, a, b, c)}, {@code ofTranslation(x, y, z)}. */
public class XyzAbcTransformation implements ITransformation {
    public static XyzAbcTransformation ofRad(double x, double y, double z, double a, double b, double c) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public static XyzAbcTransformation ofTranslation(double x, double y, double z) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
