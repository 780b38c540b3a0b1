// A stub of exactly the Noitom Hi5 SDK signatures src/Vendor/Hi5SdkMotor.cs uses, so CI can
// compile the vendor binding without the SDK. Every signature is an assumption: [verify].
// Never ship this assembly to a lab PC: it does nothing.
namespace HI5
{
    public static class HI5_Manager
    {
        public static void EnableLeftVibration(int ms) { }                 // [verify]
        public static void EnableRightVibration(int ms) { }                // [verify]
        public static bool IsLeftGloveConnected() { return false; }         // [verify]
        public static bool IsRightGloveConnected() { return false; }        // [verify]
        public static string GetDeviceSerial() { return ""; }               // [verify]
        public static string GetFirmwareVersion() { return ""; }            // [verify]
    }
}
